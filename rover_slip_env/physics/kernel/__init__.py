"""The compiled stepper (issue 13): numba implementations of one rover step per row, reading
and writing the record layouts of :mod:`.layout`. The numpy :class:`..stepper.RoverSim` stays
the readable reference; tests hold the two together."""
