"""The controller FMU: controller_model.c and its C helpers, model_data.h and its variable
table (variables.py)."""
