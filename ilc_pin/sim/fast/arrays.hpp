// numpy arrays seen from C++ through the buffer protocol, and a GIL release guard, for the
// compiled modules of ilc_pin.fast (the rollout and the norm-optimal update's loops).
#pragma once

#include <boost/python.hpp>

#include <sstream>
#include <string>
#include <vector>

namespace ilc_pin_fast {

namespace bp = boost::python;

[[noreturn]] inline void raise(PyObject *type, const std::string &message)
{
  PyErr_SetString(type, message.c_str());
  bp::throw_error_already_set();
  throw; // unreachable
}

// A C-contiguous float64 array of a given shape, released on scope exit.
class Array
{
public:
  Array(const bp::object &obj, const char *name, std::vector<Py_ssize_t> shape, bool writable)
  {
    const int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj.ptr(), &view_, flags) != 0)
      bp::throw_error_already_set();
    const std::string format = view_.format ? view_.format : "B";
    bool ok = view_.itemsize == 8
              && (format == "d" || format == "<d" || format == "=d" || format == "@d")
              && view_.ndim == static_cast<int>(shape.size());
    for (std::size_t i = 0; ok && i < shape.size(); ++i)
      ok = view_.shape[i] == shape[i];
    if (!ok)
    {
      std::ostringstream msg;
      msg << name << ": expected a C-contiguous float64 array of shape (";
      for (std::size_t i = 0; i < shape.size(); ++i)
        msg << (i ? ", " : "") << shape[i];
      msg << ")";
      PyBuffer_Release(&view_);
      raise(PyExc_ValueError, msg.str());
    }
  }
  Array(const Array &) = delete;
  Array &operator=(const Array &) = delete;
  ~Array() { PyBuffer_Release(&view_); }

  double *data() const { return static_cast<double *>(view_.buf); }

private:
  Py_buffer view_{};
};

// Releases the GIL for a loop; reacquired on every exit path, exceptions included.
class NoGil
{
public:
  NoGil() : state_(PyEval_SaveThread()) {}
  ~NoGil() { PyEval_RestoreThread(state_); }

private:
  PyThreadState *state_;
};

} // namespace ilc_pin_fast
