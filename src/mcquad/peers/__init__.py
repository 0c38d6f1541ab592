"""Other libraries' samplers run on mcquad's terms (same budget accounting, same outputs), for comparison."""
