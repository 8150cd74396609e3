env: medium-route
spec: at(2.5, -2.5); at(-2.5, -1.5)
