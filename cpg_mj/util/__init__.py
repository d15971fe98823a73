"""Foundations every layer uses: errors, number validation, bounded file I/O, the GL guard, the version."""
