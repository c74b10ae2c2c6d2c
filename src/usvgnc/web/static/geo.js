// Local NED <-> WGS84 latitude/longitude, for the cursor readout only.
//
// A local tangent-plane approximation on the WGS84 ellipsoid: north metres over the
// meridian radius of curvature M, east metres over the prime-vertical radius N times
// cos(latitude), both at the mid latitude, and the second-order drop in latitude of a
// tangent-plane step east (e^2 tan(lat) / 2MN). Against the server's geodesy (pymap3d's
// tangent plane) it is off by under 0.3 m at 2 km from the origin at 60 deg of latitude,
// less nearer the equator or the origin (the browser test checks 1 m); the paths the
// server reads and writes never go through this file.

const A_M = 6378137.0; // WGS84 semi-major axis
const F = 1 / 298.257223563;
const E2 = F * (2 - F);
const DEG = Math.PI / 180;

function radii(latDeg) {
  const s = Math.sin(latDeg * DEG);
  const w = 1 - E2 * s * s;
  return { m: (A_M * (1 - E2)) / Math.pow(w, 1.5), n: A_M / Math.sqrt(w) };
}

/** [lat_deg, lon_deg] of the local point (north_m, east_m) about origin [lat, lon]. */
export function nedToGeodetic(origin, northM, eastM) {
  const [lat0, lon0] = origin;
  const dLat = (lat, r) => northM / r.m - (eastM * eastM * Math.tan(lat * DEG)) / (2 * r.m * r.n);
  let lat = lat0 + dLat(lat0, radii(lat0)) / DEG;
  const mid = (lat0 + lat) / 2;
  const r = radii(mid);
  lat = lat0 + dLat(mid, r) / DEG;
  const lon = lon0 + (eastM / (r.n * Math.cos(mid * DEG))) / DEG;
  return [lat, lon];
}

/** "44.400000° N  8.930000° E" (6 decimals, about 0.1 m). */
export function formatLatLon(lat, lon) {
  const ns = lat >= 0 ? "N" : "S";
  const ew = lon >= 0 ? "E" : "W";
  return `${Math.abs(lat).toFixed(6)}° ${ns}  ${Math.abs(lon).toFixed(6)}° ${ew}`;
}
