name: heel_strike_chatter
description: >
  Walking at 100 steps/min where every landing foot bounces for 40 ms after touchdown (10 ms at
  300 N, 10 ms at 0 N, twice) before loading for good. The landing knee locks at the first bounce
  and stays locked through the chatter (the unloaded gaps are shorter than the debounce, so the
  foot is never clear); the touchdown is accepted once, only after the chatter (a bounce lasts less
  than the debounce); no unlock flicker, no scuff event, no fault.
samples:
  - stand: {start: 0.0, duration: 1.0}
  - walk: {start: 1.0, cadence: 100, steps: 4, first: left, chatter: 0.04, chatter_load: 300, chatter_period: 0.02}
  - stand: {start: 3.52, duration: 0.5}
expect:
  # step 0: left lands at 1.6 s
  - {t: 1.6, within: 0.01, left: locked, right: locked, phase: right_stance, until: 1.64}
  - {t: 1.55, until: 1.64, event: touchdown, count: 0}
  - {t: 1.64, within: 0.03, event: touchdown, leg: left}
  - {t: 1.64, within: 0.03, left: locked, right: locked, phase: double_support, until: 1.72}
  - {t: 1.6, until: 1.72, event: unlock, count: 0}
  # step 1: right lands at 2.2 s
  - {t: 2.2, within: 0.01, left: locked, right: locked, phase: left_stance, until: 2.24}
  - {t: 2.15, until: 2.24, event: touchdown, count: 0}
  - {t: 2.24, within: 0.03, event: touchdown, leg: right}
  - {t: 2.24, within: 0.03, left: locked, right: locked, phase: double_support, until: 2.32}
  - {t: 2.2, until: 2.32, event: unlock, count: 0}
  # steps 2 and 3 land at 2.8 s and 3.4 s
  - {t: 2.8, within: 0.01, left: locked, right: locked, until: 2.92}
  - {t: 3.4, within: 0.01, left: locked, right: locked, until: 4.0}
  - {t: 0.6, until: 4.0, event: touchdown, count: 4}
  - {t: 0.6, until: 4.0, event: unlock, count: 4}
  - {t: 0.6, until: 4.0, event: scuff_rejected, count: 0}
  - {t: 0.6, until: 4.0, fault: any, count: 0}
