env: mountaincar
spec: left_of(-0.65); right_of(-0.25); (left_of(-1.0) ensuring right_of(-1.15)); right_of(0.5)
