"""Measurements, never assertions: ``bench`` (latency, throughput, hostile mixes), ``stress``
(extreme cases and stability), ``tradeoff`` (error against run time), and their ``samples``."""
