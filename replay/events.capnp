# Schema of the contact-event stream (see replay/event_stream.hpp for the file layout).
# Each zstd data frame holds a sequence of flat-array messages, one Event per message; the
# header frame holds one Header message. Never renumber or retype a field: old streams must
# keep decoding. Add fields and union members only at the end, with the next ordinal.
@0xb3baf7d5c85a5e00;

using Cxx = import "/capnp/c++.capnp";
$Cxx.namespace("dragsim::wire");

struct Header {
  formatVersion @0 :UInt32;
  fingerprint @1 :Text;     # build fingerprint of the writer
  provenance @2 :Text;      # JSON: the writer's source version, the scenario's hash, the branch parent
}

# Begin or end of a contact between two bodies (wall ids: kBottomWallId, kTopWallId).
struct ContactChange {
  step @0 :Int64;
  first @1 :UInt32;
  second @2 :UInt32;
}

struct TracerSample {
  step @0 :Int64;
  time @1 :Float64;
  x @2 :Float64;
  y @3 :Float64;
  vx @4 :Float64;
  vy @5 :Float64;
  fxContact @6 :Float64;
  fyContact @7 :Float64;
  omega @8 :Float64;
}

struct Digest {
  step @0 :Int64;
  digest @1 :UInt64;
}

struct ForceChain {
  step @0 :Int64;
  first @1 :List(UInt32);
  second @2 :List(UInt32);
  normalForce @3 :List(Float64);
  tangentialForce @4 :List(Float64);
}

# Members are pointers to their own structs, so a contact event does not carry the
# tracer sample's nine words of data (as an inline group union would).
struct Event {
  union {
    contactBegin @0 :ContactChange;
    contactEnd @1 :ContactChange;
    tracerSample @2 :TracerSample;
    digest @3 :Digest;
    forceChain @4 :ForceChain;
  }
}
