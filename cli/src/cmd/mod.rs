//! One module per command of the `spherojam` binary (the argument struct and the function
//! that runs it); what several commands share lives beside `cmd` (configuration, parameter
//! table, errors, plotting, start states, summaries).

pub mod bench;
pub mod collect;
pub mod contact;
pub mod fit;
pub mod plot;
pub mod plot_table;
pub mod run;
pub mod sweep;
pub mod validate;
