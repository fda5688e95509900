"""Wavelet neural network (seed paper eqs. 4-5, ``network``) and the DRLS estimator of its
output weights (eq. 15, ``drls``)."""
