pass: smooth
description: "heavy: noisy capture or hand-held video tracking; rounds off accents too"
params:
  width: 4.0
