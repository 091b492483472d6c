pass: offset
description: "linear falloff: Delay_i = base_delay * i (paper Eq. 1)"
params: {base_delay: 2.0, falloff: linear}
