"""Reading (and, for ``synth``, writing) ScanNet-layout RGB-D scan folders."""
