"""The product as installed: the wheel, the container image, the compose stack."""
