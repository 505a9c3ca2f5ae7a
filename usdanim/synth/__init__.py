"""``usdanim synth``: procedural furnished rooms rendered into ScanNet-layout scan folders with ground truth."""
