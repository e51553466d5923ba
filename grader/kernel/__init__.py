"""Code that runs inside the student's kernel (released beside every student notebook)."""
