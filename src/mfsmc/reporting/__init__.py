"""The reproduction of the thesis: comparison with its published values, its claims, figures and report."""
