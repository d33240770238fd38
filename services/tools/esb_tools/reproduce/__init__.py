"""`esb reproduce`: the paper's simulations from the command line, with their figures."""
