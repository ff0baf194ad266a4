pub mod world_scans;
