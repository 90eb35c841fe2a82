// Bindings for cpp/include/hapticrig/device/{device,device_factory}.h.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "hapticrig/device/device.h"
#include "hapticrig/device/device_factory.h"
#include "json_cast.h"
#include "registry.h"

namespace py = pybind11;

namespace hapticrig::bindings {
namespace {

void InitDevice(py::module_& m) {
  py::enum_<IoStatus>(m, "IoStatus", "Result of one tick-path operation (a timeout is not an error).")
      .value("ok", IoStatus::kOk)
      .value("timeout", IoStatus::kTimeout)
      .value("refused", IoStatus::kRefused)
      .value("disconnected", IoStatus::kDisconnected)
      .value("protocol_error", IoStatus::kProtocolError)
      .value("fault", IoStatus::kFault)
      .value("invalid_command", IoStatus::kInvalidCommand);
  py::enum_<LifecycleState>(m, "LifecycleState", "unconfigured -> inactive -> active; finalized.")
      .value("unconfigured", LifecycleState::kUnconfigured)
      .value("inactive", LifecycleState::kInactive)
      .value("active", LifecycleState::kActive)
      .value("finalized", LifecycleState::kFinalized);

  py::class_<DeviceSample>(m, "DeviceSample", "One sample of the device as the host sees it.")
      .def(py::init<>())
      .def_readonly("encoder_counts", &DeviceSample::encoder_counts, "raw encoder count")
      .def_readonly("position_m", &DeviceSample::position_m, "quantized position x_hat [m]")
      .def_readonly("device_time_us", &DeviceSample::device_time_us, "device clock [us]")
      .def_readonly("sequence", &DeviceSample::sequence, "report sequence number")
      .def_readonly("echoed_sequence", &DeviceSample::echoed_sequence,
                    "newest host command sequence seen by the device")
      .def_readonly("measured_force_N", &DeviceSample::measured_force_N, "NaN if not measured")
      .def_readonly("status_flags", &DeviceSample::status_flags, "device status bits")
      .def("__repr__", [](const DeviceSample& s) {
        return py::str("DeviceSample(counts={}, position_m={}, device_time_us={}, sequence={})")
            .format(s.encoder_counts, s.position_m, s.device_time_us, s.sequence);
      });

  py::class_<DeviceInfo>(m, "DeviceInfo", "What a device says about itself.")
      .def_readonly("uri", &DeviceInfo::uri)
      .def_readonly("kind", &DeviceInfo::kind, "'sim', 'hid' or 'usb'")
      .def_readonly("name", &DeviceInfo::name)
      .def_readonly("serial", &DeviceInfo::serial)
      .def_readonly("firmware_version", &DeviceInfo::firmware_version)
      .def_readonly("delta_m", &DeviceInfo::delta_m,
                    "encoder resolution delta [m/count], exactly as x = counts * delta; 0: unquantized")
      .def_readonly("counts_per_m", &DeviceInfo::counts_per_m, "1/delta [counts/m], 0: unquantized")
      .def_readonly("force_resolution_N", &DeviceInfo::force_resolution_N,
                    "force per command unit [N] (the device applies whole units), 0: as given")
      .def_readonly("max_force_N", &DeviceInfo::max_force_N, "actuator limit [N], 0: unlimited")
      .def_readonly("period_s", &DeviceInfo::period_s, "nominal report period [s]")
      .def("to_dict", [](const DeviceInfo& i) { return JsonToPy(ToJson(i)); },
           "Every field as a dict (the form of the log header's \"device\")")
      .def("__repr__", [](const DeviceInfo& i) {
        return py::str("DeviceInfo(uri={!r}, kind={!r}, period_s={})").format(i.uri, i.kind, i.period_s);
      });

  py::class_<Device>(m, "Device", R"doc(
A device with a lifecycle: unconfigured --configure()--> inactive --activate()--> active.
Inactive devices may be read; only active devices accept force. read() and
write() return an IoStatus and never raise.)doc")
      .def_property_readonly("state", &Device::state)
      .def("configure", &Device::Configure, "unconfigured -> inactive")
      .def("activate", &Device::Activate, "inactive -> active")
      .def("deactivate", &Device::Deactivate, "active -> inactive (zero force first)")
      .def("shutdown", &Device::Shutdown, "any -> finalized (zero force first)")
      .def(
          "read",
          [](Device& d) {
            DeviceSample s;
            const IoStatus st = d.Read(&s);
            return py::make_tuple(st, s);
          },
          "Newest sample: (IoStatus, DeviceSample).")
      .def("write", &Device::Write, py::arg("force_N"),
           "Command the actuator force [N]; refused unless active.")
      .def("safe_stop", &Device::SafeStop, "Best-effort zero force.")
      .def("info", &Device::Info);

  m.def(
      "open_device",
      [](const std::string& uri, const std::string& calibration_dir) {
        DeviceOpenOptions o;
        o.calibration_dir = calibration_dir;
        return OpenDevice(uri, o);
      },
      py::arg("uri"), py::arg("calibration_dir") = "",
      "Open a device by URI (sim://phantom, sim://FILE.json?c=0.05, ...); unconfigured.");
  m.def("registered_transports", &RegisteredTransports, "URI schemes open_device accepts.");
}

const Registrar kReg(10, "device", &InitDevice);

}  // namespace
}  // namespace hapticrig::bindings
