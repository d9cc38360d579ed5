"""Design studies: designs, vectorised evaluation, sensitivity, optimisation, the stored row table."""
