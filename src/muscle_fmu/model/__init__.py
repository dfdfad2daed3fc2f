"""The model: the variable table, its equations, the converged reference solver, the paper's scheme and the protocols."""
