name: predictive_heel_strike_chatter
description: >
  The predictive policy's walk with 20 ms of heel-strike chatter at every touchdown (the load bouncing
  between 300 N and 0 every 5 ms). Within the transition window the landing foot's unloaded readings are
  chatter: each touchdown is confirmed once, the landing knee stays locked, the trailing knee is freed and
  stays free, and nothing is a fault or a scuff.
policy: predictive
config: {debounce: 0.01}
plan: {step_length: 0.5, step_duration: 0.6}
samples:
  - stand: {start: 0.0, duration: 1.0, load: 700, encoders: true}
  - walk: {start: 1.0, cadence: 100, steps: 4, first: left, encoders: true, double_support: 0.04, chatter: 0.02, chatter_period: 0.01}
expect:
  - {t: 1.6, within: 0.02, left: locked, right: unlocked, phase: left_stance, until: 2.15}
  - {t: 2.2, within: 0.02, left: unlocked, right: locked, phase: right_stance, until: 2.75}
  - {t: 1.0, until: 3.42, event: touchdown, count: 4}
  - {t: 0.5, until: 3.42, fault: any, count: 0}
  - {t: 0.0, until: 3.42, event: scuff_rejected, count: 0}
