//! Integration tests: one binary, shared helpers in `util`.

mod util;

mod architecture;
mod cli;
mod corpus;
mod daemon;
mod daemon_clock;
mod geotiff;
mod ground_risk;
mod learned;
mod link;
mod parsers;
mod readme;
mod real_sitl;
mod search_oracle;
