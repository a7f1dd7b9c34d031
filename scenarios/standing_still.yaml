name: standing_still
description: >
  Standing still for 20 s with insole noise +-15 N and an uneven 60/40 stance. After the start-up
  recovery the logic is in double support with both knees locked for the whole time: no fault, no
  liftoff, no unlock, no scuff (standing still is not a stale or impossible pattern).
samples:
  - stand: {start: 0.0, duration: 20.0, split: 0.6, noise: 15, seed: 4}
expect:
  - {t: 0.52, within: 0.03, event: recovered}
  - {t: 0.6, left: locked, right: locked, phase: double_support, until: 20.0}
  - {t: 0.6, until: 20.0, fault: any, count: 0}
  - {t: 0.6, until: 20.0, event: liftoff, count: 0}
  - {t: 0.6, until: 20.0, event: unlock, count: 0}
  - {t: 0.6, until: 20.0, event: scuff_rejected, count: 0}
