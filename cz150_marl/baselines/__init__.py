"""Model-based baseline controllers (switched UIC output feedback, see :mod:`.uic`)."""
