"""The offline learning pipeline: state reduction, closed-loop data, LSTM sweep, ensemble selection."""
