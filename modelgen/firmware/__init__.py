"""The generated controller in a firmware loop: builds, runs, instruction counts, stack use.

Only these light constants live here, so that the command line can show them without loading the
toolchains.
"""

#: seconds a firmware run lasts by default (``modelgen firmware``): long enough for every shipped
#: model with a swing-up to swing up from down, settle and hold the 3 s the settled flag asks:
#: measured on the host, settled at 4.1 s (cartpole, also with noise or delay), 2.6 s (furuta),
#: 1.5 s (pendubot) and 1.3 s (pendubot_report); tests/test_firmware.py holds them to it.
FIRMWARE_DURATION = 10.0
#: where the firmware runs: the host (gcc) or an emulated Cortex-M4F (QEMU)
TARGETS = ("host", "cortex-m4f")
#: encoder noise of the simulated HAL by default: std-dev in counts
NOISE_COUNTS = 0.0
#: actuator delays of the simulated HAL, in ticks, and the default one
DELAY_TICKS_CHOICES = (0, 1)
DELAY_TICKS = 0
