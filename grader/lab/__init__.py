"""Measurements, never assertions: ``bench`` (latency, throughput, hostile mixes), ``stress``
(extreme cases and stability), ``tradeoff`` (error against run time), the pose-free grade
``spin`` and the pose study ``poses`` over it, and their ``samples``."""
