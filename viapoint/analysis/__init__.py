"""Movement analysis of pen data and the greedy via-point extraction baseline."""
