"""Pure calibration math for armcal: arrays and dataclasses in, dataclasses out.

Nothing in this package reads or writes files, prints, or imports ``capture`` or ``drivers``.
"""
