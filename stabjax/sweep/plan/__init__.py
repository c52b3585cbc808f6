"""Planning a sweep: parameter points, initial conditions, chunks, fields, memory, ``--check`` estimates."""
