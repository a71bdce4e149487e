"""Fingertip force-sensor drivers, emulator and bag tools."""
