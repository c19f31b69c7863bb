// The connection guard's accept(2) interposer lives in its own library, skybrick::accept_guard,
// which only the server's executable links (and the tests of the guard). Without it a Server
// works, but its connections are not capped, shared per client or cut at the request deadline.
#pragma once

namespace skybrick {
// Defined by skybrick::accept_guard: calling it keeps the library linked (--as-needed).
bool AcceptGuardLinked();
}  // namespace skybrick
