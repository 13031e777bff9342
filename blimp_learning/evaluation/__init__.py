"""Measuring learning in flight: the numpy closed loop, held-out sets, the RMSE, the learning-curve figure."""
