# §5.4 PT, payload throwing (5.25), Fig. 5.3b: from hover the system moves, swings the payload and releases it at
# the last node so that it flies ballistically to the target 5 m away at the start's height (the text's origin →
# [5, 0, 0], lifted 1 m into the lab). The release point, its velocity, t_f and the flight time are all optimised.
name: PT
start: [0.0, 0.0, 1.0]
throw: {target: [5.0, 0.0, 1.0], flight_time_bounds: [0.05, 5.0]}
nodes: 50
workspace: {lower: [-1.0, -2.0, 0.1], upper: [6.0, 2.0, 3.0]}
