pass: offset
description: "ease-out falloff: Delay_i = base_delay * i * (1 - (1-t)^2) (paper Eq. 3)"
params: {base_delay: 2.0, falloff: ease_out}
