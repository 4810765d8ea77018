--[[
heliflight_act.lua: servo-level offboard output for ArduPilot 4.5 (heliflight --output actuators).

Protocol (heliflight docs/setup.md): the companion sends SET_ACTUATOR_CONTROL_TARGET (msg 139),
group_mlx 0, target_system = this vehicle; controls[i] = PWM in microseconds for servo output
channel i+1 (i = 0..7). NaN or a value outside [800, 2200] leaves that channel alone.
Each valid PWM is applied with SRV_Channels:set_output_pwm_chan_timeout(chan, pwm, HFA_TIMEOUT_MS)
(libraries/SRV_Channel/SRV_Channels.cpp): when the stream stops, the firmware's own mixer takes
each channel back by itself after the timeout.

Bindings: libraries/AP_Scripting/docs/docs.lua. mavlink:receive_chan returns the raw
mavlink_message_t: checksum(2) magic len incompat compat seq sysid compid msgid(3), payload from
byte 13; MAVLink 2 truncates trailing zero bytes, so the payload is cut at len and zero-padded.
--]]

local MSGID_HEARTBEAT = 0
local MSGID_SET_ACTUATOR_CONTROL_TARGET = 139
local MAV_TYPE_GCS = 6
local GCS_GAP_MS = 3000          -- a GCS heartbeat after this much silence is a new connection: announce again
local PAYLOAD_LEN = 43          -- uint64 time_usec, float controls[8], uint8 group_mlx, target_system, target_component
local PWM_MIN_US, PWM_MAX_US = 800, 2200
local TIMEOUT_MIN_MS, TIMEOUT_MAX_MS = 20, 1000
local RUN_PERIOD_MS = 2          -- 500 Hz polling: a 100 Hz stream reaches the servos within a cycle
local PARAM_CHECK_MS = 1000
local MAV_SEVERITY_ERROR, MAV_SEVERITY_WARNING, MAV_SEVERITY_INFO = 3, 4, 6

local PARAM_TABLE_KEY = 87
local PARAM_TABLE_PREFIX = "HFA_"
assert(param:add_table(PARAM_TABLE_KEY, PARAM_TABLE_PREFIX, 1), "heliflight_act: could not add param table HFA_")
--[[
  // @Param: HFA_TIMEOUT_MS
  // @DisplayName: heliflight servo hold time
  // @Description: how long a servo PWM from the companion is held; then the autopilot's mixer takes the channel back
  // @Range: 20 1000
  // @Units: ms
--]]
assert(param:add_param(PARAM_TABLE_KEY, 1, "TIMEOUT_MS", 100), "heliflight_act: could not add HFA_TIMEOUT_MS")

local PAD = string.rep("\0", PAYLOAD_LEN)

local function read_timeout_ms()
  local t = param:get("HFA_TIMEOUT_MS")
  if t == nil or t ~= t or t < TIMEOUT_MIN_MS or t > TIMEOUT_MAX_MS then
    return nil, t
  end
  return math.floor(t + 0.5), t
end

local timeout_ms, raw_timeout = read_timeout_ms()
local sysid = param:get("SYSID_THISMAV") or 1
local last_param_check_ms = millis()
local last_gcs_heartbeat_ms = nil

mavlink:init(10, 2)             -- receive queue depth 10, two message ids (lua_bindings.cpp lua_mavlink_init)
mavlink:register_rx_msgid(MSGID_SET_ACTUATOR_CONTROL_TARGET)
mavlink:register_rx_msgid(MSGID_HEARTBEAT)

local function announce()
  if timeout_ms then
    gcs:send_text(MAV_SEVERITY_INFO, string.format("heliflight_act: ready, timeout %d ms", timeout_ms))
  else
    gcs:send_text(MAV_SEVERITY_ERROR, string.format("heliflight_act: HFA_TIMEOUT_MS %s outside %d..%d, servo commands ignored",
      tostring(raw_timeout), TIMEOUT_MIN_MS, TIMEOUT_MAX_MS))
  end
end

-- A GCS heartbeat after a silence (a GCS that connects after boot missed the first line): announce again.
local function on_heartbeat(payload)
  if string.byte(payload, 5) ~= MAV_TYPE_GCS then
    return
  end
  local now = millis()
  if last_gcs_heartbeat_ms == nil or now - last_gcs_heartbeat_ms > GCS_GAP_MS then
    announce()
  end
  last_gcs_heartbeat_ms = now
end

local function handle(msg)
  local len = string.byte(msg, 4)
  local msgid = string.unpack("<I3", msg, 10)
  if msgid == MSGID_HEARTBEAT then
    on_heartbeat(string.sub(msg, 13, 12 + len) .. PAD)
    return
  end
  if msgid ~= MSGID_SET_ACTUATOR_CONTROL_TARGET or not timeout_ms then
    return         -- with an invalid timeout commands are drained and nothing applied
  end
  local payload = string.sub(msg, 13, 12 + len) .. PAD
  -- skip time_usec (bytes 1-8): Lua integers are 32-bit on ArduPilot, a uint64 does not unpack
  local c1, c2, c3, c4, c5, c6, c7, c8, group, target_system = string.unpack("<ffffffffBB", payload, 9)
  if group ~= 0 or target_system ~= sysid then
    return
  end
  local controls = { c1, c2, c3, c4, c5, c6, c7, c8 }
  for i = 1, 8 do
    local pwm = controls[i]
    if pwm == pwm and pwm >= PWM_MIN_US and pwm <= PWM_MAX_US then
      SRV_Channels:set_output_pwm_chan_timeout(i - 1, math.floor(pwm + 0.5), timeout_ms)
    end
  end
end

local function update()
  local now = millis()
  if now - last_param_check_ms >= PARAM_CHECK_MS then
    last_param_check_ms = now
    sysid = param:get("SYSID_THISMAV") or sysid
    local t, raw = read_timeout_ms()
    if t ~= timeout_ms then
      timeout_ms, raw_timeout = t, raw
      announce()
    end
  end
  while true do
    local msg = mavlink:receive_chan()
    if not msg then
      break
    end
    handle(msg)
  end
end

local function protected_update()
  local ok, result = pcall(update)
  if ok then
    return protected_update, RUN_PERIOD_MS
  end
  gcs:send_text(MAV_SEVERITY_ERROR, "heliflight_act: error " .. tostring(result))
  return protected_update, 100
end

announce()
return protected_update, RUN_PERIOD_MS
