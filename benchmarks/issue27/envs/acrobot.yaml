kind: gymnasium
env_id: Acrobot-v1
state: attributes
state_attributes: [state]
observation:
  - {names: [c1, s1, c2, s2, w1, w2]}
derived:
  elbow: -c1
  tip: -c1 - (c1*c2 - s1*s2)
atoms:
  elbow_above: {params: [p], halfspace: {dims: [elbow], normal: [1], offset: p}}
  elbow_below: {params: [p], halfspace: {dims: [elbow], normal: [-1], offset: -p}}
  tip_above: {params: [p], halfspace: {dims: [tip], normal: [1], offset: p}}
  slow: {params: [w], box: {dims: [w1, w2], low: [-w, -w], high: [w, w]}}
