"""Reading a sweep spec file: its sections checked, errors naming FILE: KEY."""
