name: out_of_order_message
description: >
  Walking at 100 steps/min; at 1.9025 s a left-foot message arrives whose stamp (1.85 s) is older
  than the previous left stamp (1.9 s): a late, reordered message. It is discarded, both knees
  lock (time_backwards fault on the left foot), and the logic recovers 0.5 s after the left
  contact is debounced again from the following in-order messages, into right stance with the left
  knee free; the gait then goes on normally.
samples:
  - stand: {start: 0.0, duration: 1.0}
  - walk: {start: 1.0, cadence: 100, steps: 4, first: left}
  - stand: {start: 3.52, duration: 0.5}
  - {t: 1.9025, leg: left, load: 700, stamp: 1.85}
expect:
  - {t: 1.9025, within: 0.01, fault: time_backwards, leg: left}
  - {t: 1.9025, within: 0.01, left: locked, right: locked, phase: safe, until: 2.42}
  - {t: 1.925, within: 0.51, event: recovered}
  - {t: 2.43, within: 0.01, left: unlocked, right: locked, phase: right_stance, until: 2.8}
  - {t: 2.92, within: 0.03, right: unlocked, phase: left_stance, until: 3.4}
  - {t: 0.6, until: 4.0, fault: any, count: 1}
