//! TraCI protocol constants (the subset this crate speaks), with the values of SUMO's
//! `tools/traci/constants.py`.
#![allow(missing_docs)]

/// The oldest TraCI API version we speak (SUMO 1.9 .. 1.15 report 20).
pub const MIN_API_VERSION: i32 = 20;
/// The newest API version this client was written against (SUMO 1.28 reports 22).
pub const MAX_KNOWN_API_VERSION: i32 = 22;

// Control commands.
pub const CMD_GETVERSION: u8 = 0x00;
pub const CMD_LOAD: u8 = 0x01;
pub const CMD_SIMSTEP: u8 = 0x02;
pub const CMD_SETORDER: u8 = 0x03;
pub const CMD_ADD_SUBSCRIPTION_FILTER: u8 = 0x7e;
pub const CMD_CLOSE: u8 = 0x7f;

// Domains: get, set, subscribe variable, subscribe context.
pub const CMD_GET_LANE_VARIABLE: u8 = 0xa3;
pub const CMD_GET_VEHICLE_VARIABLE: u8 = 0xa4;
pub const CMD_GET_VEHICLETYPE_VARIABLE: u8 = 0xa5;
pub const CMD_GET_ROUTE_VARIABLE: u8 = 0xa6;
pub const CMD_GET_EDGE_VARIABLE: u8 = 0xaa;
pub const CMD_GET_SIM_VARIABLE: u8 = 0xab;
pub const CMD_SET_VEHICLE_VARIABLE: u8 = 0xc4;
pub const CMD_SET_ROUTE_VARIABLE: u8 = 0xc6;
pub const CMD_SET_SIM_VARIABLE: u8 = 0xcb;
pub const CMD_SUBSCRIBE_VEHICLE_VARIABLE: u8 = 0xd4;
pub const CMD_SUBSCRIBE_SIM_VARIABLE: u8 = 0xdb;
pub const CMD_SUBSCRIBE_VEHICLE_CONTEXT: u8 = 0x84;
/// A reply to a get/subscribe command carries the command id plus this offset.
pub const RESPONSE_OFFSET: u8 = 0x10;

// Result types.
pub const RTYPE_OK: u8 = 0x00;
pub const RTYPE_NOTIMPLEMENTED: u8 = 0x01;
pub const RTYPE_ERR: u8 = 0xff;

// Value types.
pub const POSITION_LON_LAT: u8 = 0x00;
pub const POSITION_2D: u8 = 0x01;
pub const POSITION_3D: u8 = 0x03;
pub const POSITION_ROADMAP: u8 = 0x04;
pub const TYPE_POLYGON: u8 = 0x06;
pub const TYPE_UBYTE: u8 = 0x07;
pub const TYPE_BYTE: u8 = 0x08;
pub const TYPE_INTEGER: u8 = 0x09;
pub const TYPE_DOUBLE: u8 = 0x0b;
pub const TYPE_STRING: u8 = 0x0c;
pub const TYPE_STRINGLIST: u8 = 0x0e;
pub const TYPE_COMPOUND: u8 = 0x0f;
pub const TYPE_DOUBLELIST: u8 = 0x10;
pub const TYPE_COLOR: u8 = 0x11;

// Variables shared by many domains.
pub const TRACI_ID_LIST: u8 = 0x00;
pub const ID_COUNT: u8 = 0x01;
pub const LAST_STEP_VEHICLE_NUMBER: u8 = 0x10;
pub const LAST_STEP_VEHICLE_ID_LIST: u8 = 0x12;
pub const VAR_SPEED: u8 = 0x40;
pub const VAR_MAXSPEED: u8 = 0x41;
pub const VAR_POSITION: u8 = 0x42;
pub const VAR_ANGLE: u8 = 0x43;
pub const VAR_LENGTH: u8 = 0x44;
pub const VAR_COLOR: u8 = 0x45;
/// sumo-gui: the command to change a view, and a view's zoom and tracked vehicle.
pub const CMD_SET_GUI_VARIABLE: u8 = 0xcc;
pub const VAR_VIEW_ZOOM: u8 = 0xa0;
pub const VAR_TRACK_VEHICLE: u8 = 0xa6;
pub const VAR_ACCEL: u8 = 0x46;
pub const VAR_DECEL: u8 = 0x47;
pub const VAR_MINGAP: u8 = 0x4c;
pub const VAR_WIDTH: u8 = 0x4d;
pub const VAR_TYPE: u8 = 0x4f;
pub const VAR_ROAD_ID: u8 = 0x50;
pub const VAR_LANE_ID: u8 = 0x51;
pub const VAR_LANE_INDEX: u8 = 0x52;
pub const VAR_ROUTE_ID: u8 = 0x53;
pub const VAR_EDGES: u8 = 0x54;
pub const VAR_LANEPOSITION: u8 = 0x56;
pub const VAR_MOVE_TO: u8 = 0x5c;
pub const VAR_LEADER: u8 = 0x68;
pub const VAR_ACCELERATION: u8 = 0x72;
pub const VAR_FOLLOWER: u8 = 0x78;
pub const VAR_DISTANCE: u8 = 0x84;
pub const VAR_SPEEDSETMODE: u8 = 0xb3;
pub const VAR_LANECHANGE_MODE: u8 = 0xb6;
pub const VAR_ALLOWED_SPEED: u8 = 0xb7;
pub const VAR_LANEPOSITION_LAT: u8 = 0xb8;
pub const VAR_NEIGHBORS: u8 = 0xbf;

// Vehicle commands.
pub const CMD_CHANGELANE: u8 = 0x13;
pub const CMD_SLOWDOWN: u8 = 0x14;
pub const ADD: u8 = 0x80;
pub const REMOVE: u8 = 0x81;
pub const ADD_FULL: u8 = 0x85;
pub const REMOVE_VAPORIZED: i8 = 0x03;
pub const MOVE_AUTOMATIC: i32 = 0x00;

// Simulation variables.
pub const VAR_COLLISIONS: u8 = 0x23;
pub const VAR_TIME: u8 = 0x66;
pub const VAR_LOADED_VEHICLES_IDS: u8 = 0x72;
pub const VAR_DEPARTED_VEHICLES_IDS: u8 = 0x74;
pub const VAR_TELEPORT_STARTING_VEHICLES_IDS: u8 = 0x76;
pub const VAR_ARRIVED_VEHICLES_IDS: u8 = 0x7a;
pub const VAR_DELTA_T: u8 = 0x7b;
pub const VAR_MIN_EXPECTED_VEHICLES: u8 = 0x7d;
pub const VAR_COLLIDING_VEHICLES_IDS: u8 = 0x81;
pub const VAR_EMERGENCYSTOPPING_VEHICLES_IDS: u8 = 0x8a;
pub const VAR_PENDING_VEHICLES: u8 = 0x94;
pub const CMD_SAVE_SIMSTATE: u8 = 0x95;
pub const CMD_LOAD_SIMSTATE: u8 = 0x96;

// Route commands.
pub const ROUTE_ADD: u8 = 0x80;

// Context subscription filters.
pub const FILTER_TYPE_NONE: u8 = 0x00;
pub const FILTER_TYPE_LANES: u8 = 0x01;
pub const FILTER_TYPE_NOOPPOSITE: u8 = 0x02;
pub const FILTER_TYPE_DOWNSTREAM_DIST: u8 = 0x03;
pub const FILTER_TYPE_UPSTREAM_DIST: u8 = 0x04;
pub const FILTER_TYPE_LEAD_FOLLOW: u8 = 0x05;
pub const FILTER_TYPE_LATERAL_DIST: u8 = 0x0b;

/// SUMO's "no value" double; as a subscription's begin and end it means "from now, forever"
/// (what the Python client sends by default).
pub const INVALID_DOUBLE_VALUE: f64 = -1_073_741_824.0;
