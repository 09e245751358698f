"""The plant FMU: plant_model.c, model_data.h and its variable table (variables.py)."""
