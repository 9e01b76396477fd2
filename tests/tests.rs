//! Integration tests: one binary, shared helpers in `util`.

mod util;

mod search_oracle;
