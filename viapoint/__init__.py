"""viapoint: learning a handwritten letter through via-points on a physical arm."""
