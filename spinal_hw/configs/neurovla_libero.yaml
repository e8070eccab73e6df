# The upstream NeuroVLA spinal module on LIBERO (REFERENCE section 2):
# 768 -> 1536 input LIF -> 2 blocks of 1536 -> 1536 leaky integrator -> 7, T = 4 tokens.
network:
  d_in: 768
  hidden: 1536
  blocks: 2
  integrator: 1536
  d_out: 7
  timesteps: 4
  residual: false
  layer_norm: true
  persistent_state: false
numerics:
  input_bits: 8
  weight_bits: 8
  membrane_bits: 24
  beta_frac_bits: 12
  gain_bits: 16
  rsqrt_frac_bits: 8
  input_clip_percentile: 99.99
  membrane_headroom_bits: 2
array:
  columns: 64
  clock_mhz: 20.0
