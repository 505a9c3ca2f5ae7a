"""usdanim: scanned rooms to animation-ready OpenUSD stages, and sketched avatar motion over them."""

__version__ = "0.1.0"
