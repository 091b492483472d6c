pass: offset
description: "ease-in falloff: Delay_i = base_delay * i * t^2 (paper Eq. 2)"
params: {base_delay: 2.0, falloff: ease_in}
