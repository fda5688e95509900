"""The analysis layer: ``allan`` (Allan deviation, IEEE 952 fit, Kalibr), ``psd`` (Welch PSD,
spectral lines), ``attitude`` (strapdown, heading error)."""
