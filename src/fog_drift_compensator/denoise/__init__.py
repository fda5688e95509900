"""Wavelet threshold denoising (seed paper section 3, eq. 1): the batch function
(``wavelet``) and its causal sliding-window twin (``streaming``)."""
