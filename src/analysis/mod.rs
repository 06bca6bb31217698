//! Analysis of run tables and traces (issue 4): fits, scaling collapse, jamming point,
//! avalanches and the paper's models. Never imports the engine: it reads tables.
