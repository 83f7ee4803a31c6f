"""StratXplore: an error-recovering vision-and-language navigation agent for R2R and R4R.

Layers (each imports only those below it): ``cli`` > ``experiments`` > ``eval`` > ``agents`` > ``env`` > ``data``.
"""

__version__ = "0.1.0"
