"""Pure parts of the Go2 bridge: no DDS entities, no Zenoh, no clocks."""
