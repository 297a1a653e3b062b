"""Runnable demo scripts, shipped inside the wheel as ``lfdpso_pin.demos`` for ``lfdpso-pin demo``.

Each script uses the public API only; run one with ``python demos/NAME.py --help``.
"""
