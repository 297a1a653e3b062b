"""Private helpers shared by every concern: input validation, atomic files and safe reading, memory bounds, BLAS.

Nothing here knows about robots or plans; every other subpackage may import it.
"""
